"""Document 001: Yuan Guoqin, Ding Yalin, Hui Shouwen, Liu Liguo, Li Yanwei, "Laboratory calibration method of
interior orientation elements", Chinese patent CN102494698B, 2014.

- :mod:`~theograph.documents.doc001.baseline`: the patent's precision angle method and PAGM;
- :mod:`~theograph.documents.doc001.rigorous`: the collimator readings as a factor graph (the
  ``collimator`` kind's families), the result as a prior for the field;
- :mod:`~theograph.documents.doc001.scenario`: the simulated bench and the Table 1 scenario;
- :mod:`~theograph.documents.doc001.studies`: the studies' names (plain data);
- :mod:`~theograph.documents.doc001.experiment`: the studies, patent against rigorous;
- :mod:`~theograph.documents.doc001.procedure`: PAGM driven on a real turntable and camera.
"""
