# @package _global_
# Free space as the paper uses it (§4.1.2, eq. 4, 9, 10): the fingers' closing sweeps marked free,
# PC_free the centres of wholly free 4 cm cubes, eq. 9 on the unsigned distance. The default, but
# for the underwater figures (fig15, fig16, underwater6), whose files choose certified.
