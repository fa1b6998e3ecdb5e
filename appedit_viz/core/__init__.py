"""The propagation core: numpy/scipy only, no Qt and no VTK (checked by a test).

Data flows one way: dataset -> features -> graph -> system -> influence
functions -> edited parameters.
"""

from appedit_viz.core.errors import Cancelled, InputError

__all__ = ["Cancelled", "InputError"]
