"""What every layer shares and nothing else: the game's vocabulary, argument checks, data-file lookup,
atomic writes and warm worker processes. A leaf: it imports no other part of pb_pursuit, and neither PyBullet
nor numba."""
