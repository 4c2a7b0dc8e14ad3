"""Pole detection: the configuration, the detector (Algorithm 2 and the robust method), the
robust method's track and pairs, target identity, the sub-pixel refit, and their kernels."""
