"""Estimation (§4.3-4.4): likelihoods (eq. 5-10), closed-form Kabsch, vmapped ICP."""

from .icp import ICPInfo, icp
from .likelihood import (contact_error, free_error, log_contact_likelihood, log_free_likelihood,
                         log_likelihood)
from .se3 import clamp_change, inverse, kabsch, so3_exp, so3_log, transform
