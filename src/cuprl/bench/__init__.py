"""Every ``cuprl bench`` measurement (SPEC §10), as functions that return plain dicts.

One module per benchmark; the command (:mod:`cuprl.commands.bench`) only parses, calls and prints:

- :mod:`cuprl.bench.sim`: ``bench sim``, env-steps/s of the vector env, and its Markdown table;
- :mod:`cuprl.bench.render`: ``bench render``, camera frames/s with and without surface optics, stereo;
- :mod:`cuprl.bench.agent`: ``bench agent``, one update against one encoder pass (and the synthetic
  batch it times); :mod:`cuprl.bench.replay`: its replay sampling latency and bytes per transition;
- :mod:`cuprl.bench.evaluation`: ``bench eval``, evaluation episodes of an untrained agent;
- :mod:`cuprl.bench.training`: ``bench train``, a training loop end to end and its time shares;
- :mod:`cuprl.bench.memory`: ``bench memory``, resident memory over a long run of the vector env;
- :mod:`cuprl.bench.machine`: the machine, device and load every result carries.

Importing this package loads nothing else; each module imports what it measures.
"""
