"""harness.reference: the oracle. The only harness code that imports plant/ and controllers/: the same
equations the FMUs integrate, computed in one process, to judge the co-simulation against (design §2, §5).

- ``monolithic``: a scenario's plant, motors (folded in, eq 3.59), trajectory and controller integrated
  fixed-step in one process, sampled as update mode A, B or C or continuously (``reference_run`` builds it
  from a prepared run with the controller the controller FMU builds, controllers.constructors);
- ``continuous``: the converged continuous reference, the oracle for the seeds' continuous loops and the Model
  Exchange path: plant, folded motors and controller in ONE ODE under scipy's LSODA/BDF/Radau at stated
  tolerances, ``on_sample`` events at the controller's own update instants, ``converged`` (tolerances / 10);
  ``scenario_run`` builds it from a prepared run with ``monolithic``'s ``reference_plant`` and
  ``reference_controller``;
- ``ch5_readings``: the Ch. 5 readings behind the regulariser of eq 5.60 (the u3 = 0 linearisation, the
  Routh-Hurwitz slow loop, the Lyapunov quadrature); ``ch6_readings``: the §6.4.6 arm under the readings the
  seed leaves open;
- ``tables``: the design tables of both sources recomputed (CED gains, Ch. 5 gains and P blocks, Table 4.1);
- ``kernels``: the forward-dynamics kernel timings of ``flexarm bench``.

May import: plant/, controllers/, harness.engine (the vocabulary: steps_of, UpdateMode) and
``fmus.catalog`` (the codes of the plant FMU's enumerated parameters). Not harness.runs (its sibling: a
prepared run is passed in, not imported) nor anything above. The import-linter contracts in pyproject.toml
check this.
"""
