"""Importing this module pins the kernel choices (:func:`dq_numerics.pin`).

Every DQ package imports it first, so whichever DQ package a script imports first pins the
kernels before its own modules load numpy or torch.
"""

from dq_numerics.pinning import pin

pin()
