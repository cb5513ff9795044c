"""Document 000: Yuan Yun, Zhu Zhaokun, Zhang Xiaohu, Shang Yang, Yu Qifeng, "Imaging model and high-precision
calibration of quasi-concentric general theodolite-camera", Acta Optica Sinica 32(7), 2012.

- :mod:`~theograph.documents.doc000.baseline`: the paper's quasi-concentric model, linear solution and LM;
- :mod:`~theograph.documents.doc000.rigorous`: the same data as a factor graph of theograph's model;
- :mod:`~theograph.documents.doc000.family`: the paper's own residual as a factor family;
- :mod:`~theograph.documents.doc000.conversions`: the paper's parameters <-> theograph's;
- :mod:`~theograph.documents.doc000.scenario`: the simulation of section 5.1;
- :mod:`~theograph.documents.doc000.sweeps`: the sweeps' names, settings and levels (plain data);
- :mod:`~theograph.documents.doc000.experiment`: the five sweeps, document against rigorous.
"""
