"""Learning: EM monotonicity on a fixed data set, recovery of a known distribution, fit's contract."""

from __future__ import annotations

import pytest
import torch
from spn_reference import joint_table, kl_divergence, random_spn

from topo_spn.spn import SPN, FitConfig, SPNConfig, evidence_from_states, fit
from topo_spn.spn.learning import mean_log_likelihood

TARGET = SPNConfig(4, 3, num_decompositions=2, num_sums=3, num_input_mixtures=3, seed=21)
LEARNER = SPNConfig(4, 3, num_decompositions=3, num_sums=4, num_input_mixtures=4, seed=5)


def training_data(num_rows: int, missing: float = 0.0, seed: int = 0) -> torch.Tensor:
    """Samples of TARGET (states [N, V]), a fraction ``missing`` of the entries set to -1."""
    target = random_spn(TARGET, sharpness=3.0)
    generator = torch.Generator().manual_seed(seed)
    data = target.sample(num_rows, generator)
    data[torch.rand(data.shape, generator=generator) < missing] = -1
    return data


def mpe_objective(spn: SPN, data: torch.Tensor) -> float:
    """Hard EM's objective: sum_n log max_{x_missing, y} P(x_n, y)."""
    return float(spn.mpe(evidence_from_states(data, spn.num_states, spn.dtype)).log_value.sum())


def log_prior(spn: SPN, smoothing: float) -> float:
    """log of the symmetric Dirichlet(1 + smoothing) prior over all weight vectors (up to a constant)."""
    with torch.no_grad():
        weights = spn.log_weights().tensors()
    return smoothing * sum(float(w[torch.isfinite(w)].sum()) for w in weights)


@pytest.mark.parametrize("missing", [0.0, 0.3])
def test_soft_em_never_decreases_the_training_likelihood(missing: float) -> None:
    data = training_data(400, missing)
    spn = SPN(LEARNER).double()
    history = fit(spn, data, FitConfig(method="soft_em", epochs=15, smoothing=0.0, progress=False, batch_size=150))
    assert len(history) == 16
    steps = torch.tensor(history).diff()
    assert bool((steps >= -1e-10).all()), steps
    assert history[-1] > history[0] + 0.3


def test_soft_em_with_smoothing_never_decreases_the_posterior() -> None:
    data = training_data(300, 0.2)
    spn = SPN(LEARNER).double()
    objective = []
    for _ in range(8):
        lam = evidence_from_states(data, 3, torch.float64)
        objective.append(mean_log_likelihood(spn, lam) * len(data) + log_prior(spn, 0.5))
        fit(spn, data, FitConfig(method="soft_em", epochs=1, smoothing=0.5, progress=False))
    assert bool((torch.tensor(objective).diff() >= -1e-9).all()), objective


@pytest.mark.parametrize("missing", [0.0, 0.3])
def test_hard_em_never_decreases_its_mpe_objective(missing: float) -> None:
    data = training_data(400, missing, seed=1)
    spn = SPN(LEARNER).double()
    objective = [mpe_objective(spn, data)]
    for _ in range(10):
        fit(spn, data, FitConfig(method="hard_em", epochs=1, smoothing=0.0, progress=False))
        objective.append(mpe_objective(spn, data))
    assert bool((torch.tensor(objective).diff() >= -1e-9).all()), objective
    assert objective[-1] > objective[0]


# KL(target || learned) in nats after fitting 5000 samples of a 81-state distribution; the
# sampling noise alone, KL(target || empirical frequencies), is 0.026 here.
KL_BOUNDS = {"soft_em": 0.02, "adam": 0.03, "hard_em": 0.2}


@pytest.mark.parametrize("method", list(KL_BOUNDS))
def test_learning_recovers_a_known_distribution(method: str) -> None:
    data = training_data(5000)
    spn = SPN(LEARNER).double()
    batch = 1000 if method == "adam" else 5000
    fit(spn, data, FitConfig(method=method, epochs=20, progress=False, batch_size=batch, learning_rate=0.05))
    _, target = joint_table(random_spn(TARGET, sharpness=3.0))
    _, learned = joint_table(spn)
    assert kl_divergence(target, learned) < KL_BOUNDS[method]


def test_fit_accepts_evidence_tensors_and_matches_integer_data() -> None:
    data = training_data(200, 0.25)
    by_states, by_evidence = SPN(LEARNER).double(), SPN(LEARNER).double()
    config = FitConfig(method="soft_em", epochs=3, progress=False)
    history = fit(by_states, data, config)
    assert history == pytest.approx(fit(by_evidence, evidence_from_states(data, 3, torch.float64), config), abs=1e-12)


@pytest.mark.parametrize("method", ["soft_em", "hard_em", "adam"])
def test_row_weights_equal_repeated_rows(method: str) -> None:
    distinct = training_data(40, 0.2, seed=3)
    counts = torch.randint(0, 4, (40,), generator=torch.Generator().manual_seed(4))
    counts[0] = 2
    config = FitConfig(method=method, epochs=4, progress=False, batch_size=1000)
    weighted, repeated = SPN(LEARNER).double(), SPN(LEARNER).double()
    history = fit(weighted, distinct, config, row_weights=counts)
    expected = fit(repeated, distinct.repeat_interleave(counts, dim=0), config)
    assert history == pytest.approx(expected, abs=1e-9)
    with torch.no_grad():
        for a, b in zip(weighted.log_weights().tensors(), repeated.log_weights().tensors()):
            torch.testing.assert_close(a.exp(), b.exp(), rtol=0, atol=1e-9)


@pytest.mark.parametrize("row_weights", [torch.ones(3), torch.zeros(4), -torch.ones(4), torch.full((4,), float("nan"))])
def test_bad_row_weights_are_rejected(row_weights: torch.Tensor) -> None:
    with pytest.raises(ValueError, match="row_weights"):
        fit(SPN(LEARNER), training_data(4), FitConfig(progress=False), row_weights=row_weights)


def test_fit_shows_a_progress_bar(capsys: pytest.CaptureFixture[str]) -> None:
    fit(SPN(LEARNER), training_data(50), FitConfig(method="hard_em", epochs=2, progress=True))
    assert "fit hard_em" in capsys.readouterr().err


def test_em_keeps_weights_positive_with_smoothing() -> None:
    data = torch.zeros(100, 4, dtype=torch.long)  # states 1 and 2 never seen
    spn = SPN(LEARNER)
    fit(spn, data, FitConfig(method="hard_em", epochs=3, smoothing=0.01, progress=False))
    assert bool((spn.log_weights().inputs > float("-inf")).all())
    assert bool(torch.isfinite(spn.log_likelihood(evidence_from_states(torch.ones(1, 4, dtype=torch.long), 3))).all())


@pytest.mark.parametrize(
    "kwargs",
    [{"method": "sgd"}, {"epochs": -1}, {"batch_size": 0}, {"smoothing": -1.0}, {"learning_rate": 0.0}],
)
def test_invalid_fit_configs_are_rejected(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="FitConfig"):
        FitConfig(**kwargs)


def test_fit_rejects_bad_data() -> None:
    spn = SPN(LEARNER)
    with pytest.raises(ValueError, match="at least one"):
        fit(spn, torch.zeros(0, 4, dtype=torch.long), FitConfig(progress=False))
    with pytest.raises(ValueError, match="lie in"):
        fit(spn, torch.full((3, 4), 3), FitConfig(progress=False))
    with pytest.raises(ValueError, match="shape"):
        fit(spn, torch.zeros(3, 5, dtype=torch.long), FitConfig(progress=False))


def test_soft_em_separates_rare_states_that_never_co_occur() -> None:
    """The COLD failure mode of a near-uniform start: two rare states (small and large
    offices) that pair only with themselves were merged by EM into one. From the peaked start
    the learned pair joint matches the empirical one."""
    joint = torch.tensor(
        [
            [0.001, 0.025, 0.004, 0.005, 0.021],
            [0.025, 0.415, 0.001, 0.005, 0.014],
            [0.004, 0.001, 0.054, 0.001, 0.0],
            [0.005, 0.005, 0.001, 0.095, 0.0],
            [0.021, 0.014, 0.0, 0.0, 0.285],
        ],
        dtype=torch.float64,
    )
    joint = joint / joint.sum()
    rows = torch.cartesian_prod(torch.arange(5), torch.arange(5))
    spn = SPN(SPNConfig(2, 5, num_sums=5, num_input_mixtures=5, seed=0)).double()
    fit(spn, rows, FitConfig(method="soft_em", epochs=100, smoothing=0.0, progress=False), joint.flatten() * 1000)
    learned = spn.log_likelihood(evidence_from_states(rows, 5, torch.float64)).exp().detach().view(5, 5)
    assert float((learned - joint).abs().sum()) / 2 < 0.02
    assert float(learned[2, 3]) < 0.01  # small and large offices stay apart
