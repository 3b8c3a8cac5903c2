"""The command line: the top layer, the only code that imports all three packages."""
