"""Reports: the pair, ensemble and capacity reports."""
