"""Counter-based random streams: bit-exact against a pure-Python reference, per-agent independence."""

import torch

from somtd import rng

M64 = (1 << 64) - 1
G = 0x9E3779B97F4A7C15


def _ref_bits(seed: int, stream: int, counter: int, i: int) -> int:
    mix = lambda x: rng.splitmix64((x - G) & M64)  # noqa: E731 - the finaliser without the increment
    key = rng.splitmix64(rng.splitmix64(stream) ^ (counter & M64))
    h = mix((seed * G + key) & M64)
    return rng.splitmix64((h + i * G) & M64) >> 32


def test_bits_equal_python_reference_including_wrapping():
    seeds = torch.tensor([0, 7, 2**31 - 1, 123456789], dtype=torch.int64)
    for stream, counter in ((1, 0), (3, 17), (9, 2**40 + 5)):
        got = rng.random_bits(seeds, stream, counter, (2, 3))  # [4, 2, 3]
        for a, seed in enumerate(seeds.tolist()):
            for i in range(6):
                assert got[a].reshape(-1)[i].item() == _ref_bits(seed, stream, counter, i)


def test_tensor_counter_equals_int_counter():
    seeds = torch.tensor([3, 4])
    a = rng.random_bits(seeds, 2, 11, (5,))
    b = rng.random_bits(seeds, 2, torch.full((2, 5), 11), (5,))
    assert torch.equal(a, b)


def test_agent_stream_does_not_depend_on_the_batch():
    seeds = torch.tensor([5, 6, 7])
    full = rng.uniform(seeds, rng.STREAM_EXPLORE, 42, (4, 3))
    assert torch.equal(full[1:2], rng.uniform(seeds[1:2], rng.STREAM_EXPLORE, 42, (4, 3)))
    assert not torch.equal(full[0], full[1])
    assert not torch.equal(full, rng.uniform(seeds, rng.STREAM_EXPLORE, 43, (4, 3)))
    assert not torch.equal(full, rng.uniform(seeds, rng.STREAM_EXPLORE_ACTION, 42, (4, 3)))


def test_uniform_and_choices_are_uniform():
    u = rng.uniform(torch.tensor([1]), 1, 0, (200_000,))
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean().item() - 0.5) < 0.005 and abs(u.std().item() - (1 / 12) ** 0.5) < 0.005
    mask = torch.tensor([True, False, True, True]).expand(1, 30_000, 4)
    pick = rng.choose_masked(torch.tensor([2]), 1, 0, mask)  # [1, 30000]
    counts = torch.bincount(pick.reshape(-1), minlength=4)
    assert counts[1] == 0 and all(abs(c / 30_000 - 1 / 3) < 0.02 for c in counts[[0, 2, 3]].tolist())
    n = rng.normal(torch.tensor([3]), 1, 0, (100_000,))
    assert abs(n.mean().item()) < 0.02 and abs(n.std().item() - 1) < 0.02


def test_stream_registry_ids_are_distinct_and_planning_kept():
    assert len(set(rng.STREAMS.values())) == len(rng.STREAMS)
    assert rng.STREAMS["planning"] == rng.STREAM_PLANNING == 101
