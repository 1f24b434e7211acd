"""Data: ``readers`` of the dataset files and the ``synthesis`` stream over them (synthesis
imports readers, never the reverse), sharing rows, crops and bodies (here).
"""
