"""The names the thesis gives to indoor structures and door types (Tables 5.1 and 5.2).

They are the values of the State variable of the structure program
(:func:`programs.structure.structure`), which takes them as an argument: the vocabulary
belongs to the domain, not to the program.
"""

__all__ = ["DOORS", "STRUCTURES"]

#: Table 5.1's indoor structures: corridor, left/right L, left/right/middle T, X crossing
STRUCTURES = ("corridor", "left_L", "right_L", "left_T", "right_T", "middle_T", "X")
#: Table 5.2's door types
DOORS = ("none", "closed", "open", "partly_open_left", "partly_open_right")
