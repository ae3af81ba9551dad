"""The independent numpy oracle: the model, controllers, velocity estimate and
loop written again from the paper, sharing no code with the package, so that
the C core is checked against something other than itself."""
