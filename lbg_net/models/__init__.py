"""Skill models (numerics only; imports errors and nothing else of lbg_net): GMM-HMM
(Baum-Welch, BIC), streaming window scorer, HMM-GMR, HCRF, SEDS, classifiers and skill
discrimination, model files.

No Zenoh here; services wrap these objects. See docs/models.md. Import the
submodules directly (``from lbg_net.models.hmm import GMMHMM``) so that importing
the package stays cheap.
"""
