"""A kept factorisation's step that contact's CCD cuts keeps the factorisation even when
it is longer than the step before (``FactorizationReuse.accepted``): the iterates then
advance by fractions of their steps, and the step's growth is the pairs' doing, not the
factorisation's age. (On the contact demo: 100 factorisations against 123 and 660 Newton
iterations against 699; bench/README.md, "Contact".)"""

from secondary.factor_reuse import FactorizationReuse


def test_a_cut_step_that_grows_keeps_the_factorisation():
    for cut, stale_after in ((False, False), (True, True)):
        r = FactorizationReuse(enabled=True, rate_limit=1.0, ready=True)
        r.accepted(1.0, r.rate(1.0))  # the first stale step: no rate yet
        assert r.stale
        r.accepted(1.5, r.rate(1.5), cut)  # 1.5 times the step before
        assert r.stale is stale_after
