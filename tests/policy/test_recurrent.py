"""The recurrent baselines' actor-critic: the LSTM state is zeroed at episode starts and carried otherwise."""

import torch

from semantic_exploration.config import LITE, PAPER
from semantic_exploration.policy.recurrent import LSTM_UNITS, build_recurrent_policy


def _policy(channels: int = 3) -> torch.nn.Module:
    return build_recurrent_policy(LITE.network, channels, (32, 32), torch.Generator().manual_seed(0)).eval()


def test_unroll_equals_stepping_one_at_a_time() -> None:
    policy = _policy()
    generator = torch.Generator().manual_seed(1)
    images = torch.rand((5, 3, 3, 32, 32), generator=generator) * 2 - 1
    starts = torch.zeros((5, 3), dtype=torch.bool)
    starts[0] = True
    starts[2, 1] = True  # robot 1 starts a new episode at t = 2
    state = policy.initial_state(3)
    stepped_logits, stepped_values = [], []
    with torch.no_grad():
        for t in range(5):
            logits, value, state = policy(images[t], state, starts[t])
            stepped_logits.append(logits)
            stepped_values.append(value)
        unrolled_logits, unrolled_values, final = policy.unroll(images, policy.initial_state(3), starts)
    torch.testing.assert_close(unrolled_logits, torch.stack(stepped_logits))
    torch.testing.assert_close(unrolled_values, torch.stack(stepped_values))
    torch.testing.assert_close(final[0], state[0])


def test_state_is_reset_at_episode_starts_and_carried_otherwise() -> None:
    policy = _policy(channels=1)
    generator = torch.Generator().manual_seed(2)
    first, second = (torch.rand((2, 1, 32, 32), generator=generator) for _ in range(2))
    with torch.no_grad():
        _, _, state = policy(first, policy.initial_state(2), torch.ones(2, dtype=torch.bool))
        assert state[0].abs().sum() > 0
        fresh_logits, fresh_value, _ = policy(second, policy.initial_state(2))
        logits, value, _ = policy(second, state, torch.tensor([True, False]))
    # Robot 0 starts an episode: exactly a fresh state. Robot 1 carries what it saw in `first`.
    torch.testing.assert_close(logits[0], fresh_logits[0])
    torch.testing.assert_close(value[0], fresh_value[0])
    assert not torch.allclose(logits[1], fresh_logits[1])


def test_gradients_reach_the_trunk_through_time() -> None:
    policy = _policy()
    images = torch.rand((4, 2, 3, 32, 32), generator=torch.Generator().manual_seed(3))
    logits, values, _ = policy.unroll(images, policy.initial_state(2), torch.zeros((4, 2), dtype=torch.bool))
    (logits.sum() + values.sum()).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.parameters())
    assert policy.lstm.hidden_size == LSTM_UNITS


def test_paper_size_uses_a_resnet50_trunk() -> None:
    policy = build_recurrent_policy(PAPER.network, 1, (257, 257))
    assert policy.pool and policy.trunk.out_channels == 2048
