"""The fault campaign behind ``reisom bench faults``: hostile MANO pickles and bag mutants, loaded or run in a
worker so crashes and hangs are counted outcomes."""
