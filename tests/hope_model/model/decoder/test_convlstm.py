from __future__ import annotations

import torch

from hope_model.model.decoder import ConvLSTMCell, ConvLSTMRefiner


@torch.no_grad()
def test_cell_equals_the_lstm_equations():
    torch.manual_seed(0)
    cell = ConvLSTMCell(3, 4)
    x, h, c = torch.randn(1, 3, 5, 5), torch.randn(1, 4, 5, 5), torch.randn(1, 4, 5, 5)
    gates = torch.nn.functional.conv2d(torch.cat([x, h], 1), cell.gates.weight, cell.gates.bias, padding=1)
    i, f, o, g = gates[:, :4].sigmoid(), gates[:, 4:8].sigmoid(), gates[:, 8:12].sigmoid(), gates[:, 12:].tanh()
    c_next = f * c + i * g
    h2, c2 = cell(x, h, c)
    torch.testing.assert_close(c2, c_next)
    torch.testing.assert_close(h2, o * c_next.tanh())


@torch.no_grad()
def test_refiner_starts_from_p1_and_unrolls_every_step():
    torch.manual_seed(0)
    ref = ConvLSTMRefiner(3, 6, 4)
    coarse, p1 = torch.randn(2, 3, 8, 7, 7), torch.randn(2, 6, 7, 7)
    out = ref(coarse, p1)
    assert out.shape == (2, 4, 8, 7, 7)
    h, c = ref.init_h(p1), ref.init_c(p1)
    h, c = ref.cell(coarse[:, :, 0], h, c)
    h, c = ref.cell(coarse[:, :, 1], h, c)
    torch.testing.assert_close(out[:, :, 1], h)
    other = ref(coarse, p1 + 1)  # P1 is the initial state: it changes every step's output
    assert not torch.allclose(other[:, :, 7], out[:, :, 7])
