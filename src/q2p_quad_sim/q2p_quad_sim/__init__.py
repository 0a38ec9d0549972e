"""The platform: quad dynamics written once (CasADi and numeric), motor lag, the quad_sim node."""
