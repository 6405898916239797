"""The paper's studies: the attitude comparison (Section 3.1, Table 3) and the closed loop (Section 3.2).

The preset names are here, import-light, for the command line's help.
"""

#: The study presets (TOML files in quadctl/data/presets): the paper's values as printed, and corrected.
PRESETS: tuple[str, ...] = ("printed", "corrected")
DEFAULT_PRESET = "corrected"

__all__ = ["DEFAULT_PRESET", "PRESETS"]
