"""Per-band layers for the PyTorch peers: K independent affine maps or MLPs on (K, N, .) in one baddbmm each,
initialised as nn.Linear (uniform in +-1/sqrt(fan_in)), tanh between layers. Shared by latent_ode_torch.py and
recurrent_torch.py."""
import math

import torch


class BandLinear(torch.nn.Module):
    def __init__(self, k, fi, fo):
        super().__init__()
        b = 1 / math.sqrt(fi)
        self.w = torch.nn.Parameter(torch.empty(k, fi, fo).uniform_(-b, b))
        self.b = torch.nn.Parameter(torch.empty(k, 1, fo).uniform_(-b, b))

    def forward(self, x):  # (K, N, in) -> (K, N, out)
        return torch.baddbmm(self.b, x, self.w)


class BandMlp(torch.nn.Module):
    def __init__(self, k, widths):
        super().__init__()
        self.layers = torch.nn.ModuleList(BandLinear(k, a, b) for a, b in zip(widths[:-1], widths[1:]))

    def forward(self, x):
        for i, l in enumerate(self.layers):
            x = l(x)
            if i + 1 < len(self.layers):
                x = torch.tanh(x)
        return x
