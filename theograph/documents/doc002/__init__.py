"""Document 002: Liu Yaodeng, Lü Yaowen et al., "Projection centre and triple difference detection method of
T-type photoelectric theodolite", Acta Optica Sinica 44(2), 2024.

- :mod:`~theograph.documents.doc002.baseline`: the paper's two-pole face-left/face-right linear method and LM;
- :mod:`~theograph.documents.doc002.rigorous`: the pole images and two-face readings as a factor graph;
- :mod:`~theograph.documents.doc002.family`: the paper's own reprojection residual as a factor family;
- :mod:`~theograph.documents.doc002.conversions`: the paper's parameters <-> theograph's;
- :mod:`~theograph.documents.doc002.scenario`: the simulation of section 4.1;
- :mod:`~theograph.documents.doc002.studies`: the studies' names, figures and units (plain data);
- :mod:`~theograph.documents.doc002.experiment`: the noise sweep, paper against rigorous;
- :mod:`~theograph.documents.doc002.procedure`: the two-face procedure on a motorised theodolite.
"""
