"""The cellular automaton: the compiled kernel, its tables, the model, the toll, studies, rings."""
