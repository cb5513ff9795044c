"""The sweeps of document 000, section 5.1: which scenario setting each varies, over which levels.

Plain data (no numpy), so that the command line lists the sweeps without importing the experiment.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Sweep:
    """One sweep: ``field`` of :class:`~theograph.documents.doc000.scenario.QuasiConcentricScenarioSettings` takes ``levels`` (in ``unit``);
    the other noise settings stay at their base values.  ``field = "eccentricity_mm"`` is the simulated
    eccentricity of :func:`~theograph.documents.doc000.experiment.with_eccentricity` instead (not one of the document's sweeps).  ``rigorous``:
    overrides of :class:`~theograph.documents.doc000.rigorous.RigorousSettings` for this sweep (as keyword pairs)."""

    name: str
    field: str
    unit: str
    levels: tuple[float, ...]
    title: str
    figure: str
    rigorous: tuple = ()


def _levels(stop, step):
    n = int(round(stop / step))
    return tuple(float(round(i * step, 10)) for i in range(n + 1))


SWEEPS: dict[str, Sweep] = {s.name: s for s in (
    Sweep("object-noise", "object_noise_mm", "mm", _levels(20, 1), "object-point noise", "Fig. 5"),
    Sweep("image-noise", "image_noise_px", "px", _levels(1.0, 0.05), "image-point noise", "Fig. 6"),
    Sweep("centre-noise", "centre_noise_mm", "mm", _levels(100, 5), "optical-centre noise", "Fig. 7"),
    Sweep("encoder-noise", "encoder_noise_arcsec", "arcsec", _levels(20, 1), "encoder (A, E) noise", "Fig. 8"),
    Sweep("focal-error", "focal_init_sigma_px", "px", _levels(4000, 200), "focal-length initial error", "Fig. 9"),
    Sweep("eccentricity", "eccentricity_mm", "mm", _levels(100, 10), "eccentricity per axis",
          "(not in the document)", rigorous=(("eccentricity_sigma_m", 0.1),)),
)}
#: The five sweeps of the document's section 5.1 (what ``all`` runs).
DOCUMENT_SWEEPS = ("object-noise", "image-noise", "centre-noise", "encoder-noise", "focal-error")
