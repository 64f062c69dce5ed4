"""``rotor_noise`` in training: white noise on the rotor channels of the training windows only,
its standard deviation (channel units) drawn per window and rotor from 0..rotor_noise."""

from __future__ import annotations

import torch

from training.train import _rotor_noise


def test_noise_on_the_rotor_channels_only_within_its_bound() -> None:
    z = torch.zeros((256, 100, 16))
    rotors = [12, 13, 14, 15]
    scale = [1.0] * 12 + [100.0] * 4  # normalisation: 100 us per unit on the rotor channels
    gen = torch.Generator().manual_seed(0)
    out = _rotor_noise(z, rotors, scale, 60.0, gen)
    assert torch.equal(out[:, :, :12], z[:, :, :12]) and torch.equal(z, torch.zeros_like(z))
    sd_us = 100.0 * out[:, :, rotors].std(dim=1)  # (B, R): per window and rotor
    assert float(sd_us.max()) < 60.0 * 1.25 and float(sd_us.min()) < 10.0
    assert 25.0 < float(sd_us.mean()) < 35.0  # uniform on 0..60 us: mean 30
    assert _rotor_noise(z, rotors, scale, 0.0, gen) is z
