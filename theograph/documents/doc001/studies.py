"""The studies of the document 001 experiment, by name (plain data, so that the command line lists them
without importing the experiment; :mod:`theograph.documents.doc001.experiment` runs them)."""

STUDY_NAMES = ("offset", "field-angle", "table1")
