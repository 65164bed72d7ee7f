"""Star identification and attitude: the lost-in-space solve of paper 000 §4 and beyond."""
