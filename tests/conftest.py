import os
import sys

import jax

# The library never flips global switches; tests opt in to float64 here.
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, os.path.dirname(__file__))
