"""Skill models for learning-based guidance: GMM-HMM (Baum-Welch, BIC), streaming
window scorer, HMM-GMR, HCRF, classifiers and skill discrimination, model files.

No Zenoh here; services wrap these objects. See docs/models.md. Import the
submodules directly (``from lbg_net.models.hmm import GMMHMM``) so that importing
the package stays cheap.
"""
