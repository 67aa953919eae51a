//! Special functions, accurate to near machine precision over the ranges the
//! method uses (integer shapes 1..=1000 and beyond).
