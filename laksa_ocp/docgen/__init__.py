"""Generators of the documentation's reference pages from the code itself (the argument
parser, the readers of problem files, the parameter schemas and build options of the
models), so that the pages cannot drift from what the code accepts."""
