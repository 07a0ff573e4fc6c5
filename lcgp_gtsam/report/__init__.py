"""Reports: the paper reproduction, result figures and scenario drawing."""
