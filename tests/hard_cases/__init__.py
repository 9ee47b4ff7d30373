"""Hard cases and bad input as a property of the whole project (issue 7).

Each module drives one concept's public functions with adversarial inputs
and checks the defined result listed in ``docs/reliability.md``.  Files named
``pending_<module>.py`` are not collected: they hold the reproductions of
bugs found in other modules, until their owners fix them.
"""
