"""Example methods that show how to add a method (README "Add your own method"); the tests
train them. Register one with a line in :data:`methods.METHOD_MODULES`, e.g.
``"cem_linear": "methods.examples.cem_linear"``.
"""
