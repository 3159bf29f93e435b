# One cell of the park grid. The park is N x N cells, row-major; (0, 0) is the top-left cell.

uint16 row  # row index, 0..N-1, counted from the top
uint16 col  # column index, 0..N-1, counted from the left
