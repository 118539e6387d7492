"""Whole studies: the paper's numerical example, the experiment of Sec. 6 in software, Monte Carlo campaigns.

The paper's example is :func:`reproduce` (:mod:`cablequad.studies.paper`); the experiment and the campaigns are
the subpackages :mod:`cablequad.studies.experiment` and :mod:`cablequad.studies.campaigns`.
"""

from .paper import PaperResult, reproduce

__all__ = ["PaperResult", "reproduce"]
