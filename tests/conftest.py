"""Test-wide settings: one torch thread (bit-for-bit results need a fixed thread count, and one is fastest
on this 2-core machine when the other core is busy)."""

import torch

torch.set_num_threads(1)
