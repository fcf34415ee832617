"""Wire physics as CasADi expressions: special functions, transition rates, one wire."""
