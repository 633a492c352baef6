"""Estimation (§4.3-4.4): likelihoods (eq. 5-10), closed-form Kabsch, vmapped ICP, Batch RANSAC
(§4.3.2) and BRICPPF (Algorithm 1)."""

from .batch_ransac import (PAPER_CASES, Hypotheses, RansacParams, Triplets, batch_ransac, best, cloud_features,
                           propose_triplets)
from .bricppf import (BRICPPFParams, Observation, ParticleState, StepInfo, contact_free_weight, contact_weight,
                      dead_state, init, step, step_with_hypotheses)
from .diagnosis import FIT_STATISTICS, answer_fit, truth_and_answer_scores
from .icp import ICPInfo, icp
from .likelihood import (contact_error, free_error, log_contact_likelihood, log_free_likelihood,
                         log_likelihood)
from ..geometry.se3 import clamp_change, inverse, kabsch, so3_exp, so3_log, transform
from . import reference          # the NumPy/SciPy reference of one step (oracle, baseline)
from .registry import Estimator, NoState, estimator_names, get_estimator, register_estimator
