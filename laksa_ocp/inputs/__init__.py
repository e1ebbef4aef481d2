"""The input layer: every reader of a TOML file or table.

* :mod:`~laksa_ocp.inputs.toml` - strict access to tables (:class:`Reader`);
* :mod:`~laksa_ocp.inputs.schema` - option blocks declared once as dataclasses, read and
  documented from that declaration;
* :mod:`~laksa_ocp.inputs.parameters` - parameter files;
* :mod:`~laksa_ocp.inputs.kite_flex`, :mod:`~laksa_ocp.inputs.aero_polynomial`,
  :mod:`~laksa_ocp.inputs.kite_elastic` - model-specific parameter files;
* :mod:`~laksa_ocp.inputs.laws` - the ``[control]`` table;
* :mod:`~laksa_ocp.inputs.ocp`, :mod:`~laksa_ocp.inputs.periodic`,
  :mod:`~laksa_ocp.inputs.branch`, :mod:`~laksa_ocp.inputs.problem` - problem files.
"""
