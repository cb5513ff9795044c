"""The studies of the document 002 experiment (section 4.1, figures 5-7): each one's name, the key of
:data:`theograph.documents.doc002.scenario.STUDIES` it varies, its figure, the unit of its levels and its
title.  Plain data, so that the command line lists them without importing the experiment.
"""

STUDY_NAMES = {"noise": "noise", "tx": "t_x", "near-distance": "near_distance"}
FIGURES = {"noise": "Fig. 5", "tx": "Fig. 6", "near-distance": "Fig. 7"}
STUDY_UNITS = {"noise": "px", "tx": "m", "near-distance": "m"}
STUDY_TITLES = {"noise": "image noise sigma", "tx": "t_x", "near-distance": "near-pole distance L1"}
