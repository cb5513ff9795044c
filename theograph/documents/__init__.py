"""The three reference documents, each a thin layer over the common core (one subpackage per document).

Every document has its own method implemented faithfully as a reproducible baseline (``baseline``), the
rigorous version as a function that builds a :class:`~theograph.graph.Problem` from the common observation
kinds and factor families and solves it with the common solver (``rigorous``), its simulated scenario
(``scenario``), its experiment comparing the two (``experiment``), the conversions between the document's
parameters and theograph's instrument model (``conversions``) and, where it has one, the document's own
residual as a factor family (``family``) and its measuring procedure on real instruments (``procedure``).

- :mod:`theograph.documents.doc000`: Yuan Yun, Zhu Zhaokun, Zhang Xiaohu, Shang Yang, Yu Qifeng, "Imaging
  model and high-precision calibration of quasi-concentric general theodolite-camera", Acta Optica Sinica
  32(7), 2012 -- document 000;
- :mod:`theograph.documents.doc001`: Yuan Guoqin, Ding Yalin, Hui Shouwen, Liu Liguo, Li Yanwei, "Laboratory
  calibration method of interior orientation elements", Chinese patent CN102494698B, 2014 -- document 001;
- :mod:`theograph.documents.doc002`: Liu Yaodeng, Lü Yaowen et al., "Projection centre and triple difference
  detection method of T-type photoelectric theodolite", Acta Optica Sinica 44(2), 2024 -- document 002.

Nothing in the core imports this package; factor families in :mod:`theograph.factors` never import a
baseline.
"""
