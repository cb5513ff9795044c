"""Field procedures driven through the instrument drivers (theograph.instruments).

- :mod:`theograph.procedures.measure` -- finding and measuring the targets in whole frames.

The documents' own procedures live with the documents: document 001's PAGM on a turntable and camera in
:mod:`theograph.documents.doc001.procedure`, document 002's two-face pole procedure on a motorised
theodolite in :mod:`theograph.documents.doc002.procedure`.
"""
