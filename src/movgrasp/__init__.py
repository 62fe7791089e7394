"""movgrasp.

Importing the package holds torch's CPU kernels to AVX2 (:mod:`movgrasp.cpu`), so that trained
weights, trials and ``dvc.lock`` agree bit for bit across x86-64 machines.
"""

from movgrasp.cpu import pin_vector_isa as _pin_vector_isa

_pin_vector_isa()
