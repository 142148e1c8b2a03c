"""The batched L-BFGS of the MLP ensemble finds what scipy's L-BFGS-B finds, problem by
problem, whatever else shares the batch."""
import numpy as np
import pytest
import torch
from scipy.optimize import minimize, rosen, rosen_der

from surrogate.lbfgs import minimize_batch


def rosenbrock(x, rows):
    """The Rosenbrock function of each row of x (b, P) and its gradient."""
    x = x.detach().requires_grad_()
    f = (100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2).sum(1)
    g, = torch.autograd.grad(f.sum(), x)
    return f.detach(), g


@pytest.fixture(scope="module")
def starts():
    return torch.as_tensor(np.random.default_rng(0).uniform(-2.0, 2.0, (6, 5)))


def test_each_problem_reaches_the_minimum_scipy_reaches(starts):
    """From each start, the batch ends where scipy's L-BFGS-B ends (the 5-d Rosenbrock
    function has a global minimum at 1 and a local one near x1 = -1) in a similar number
    of iterations."""
    x, f, it = minimize_batch(rosenbrock, starts, max_iter=2000, gtol=1e-8)
    for j in range(len(starts)):
        ref = minimize(rosen, starts[j].numpy(), jac=rosen_der, method="L-BFGS-B",
                       options={"gtol": 1e-8, "maxiter": 2000})
        assert np.abs(x[j].numpy() - ref.x).max() < 1e-4, j
        assert float(f[j]) == pytest.approx(ref.fun, abs=1e-8)
        assert it[j] <= 2 * ref.nit + 10, (j, it[j], ref.nit)


def test_a_problem_does_not_depend_on_the_others_in_its_batch(starts):
    """Alone or in a batch of six, a problem takes the same steps: the same iterations
    and the same point up to the rounding of the batched sums."""
    x, _, it = minimize_batch(rosenbrock, starts, max_iter=2000, gtol=1e-8)
    for j in (0, 3):
        xj, _, itj = minimize_batch(rosenbrock, starts[j:j + 1], max_iter=2000, gtol=1e-8)
        assert itj[0] == it[j]
        assert torch.allclose(xj[0], x[j], atol=1e-10)


def test_the_iteration_budget_stops_every_problem(starts):
    _, _, it = minimize_batch(rosenbrock, starts, max_iter=5, gtol=1e-12)
    assert (it == 5).all()
