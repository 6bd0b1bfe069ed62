"""Movies and the rollers in them: readers, Crocker-Grier detection, linking."""
