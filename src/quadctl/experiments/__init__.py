"""The paper's studies: the attitude comparison (Section 3.1, Table 3) and the closed loop (Section 3.2)."""
