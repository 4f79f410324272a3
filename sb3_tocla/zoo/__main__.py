"""``python -m sb3_tocla.zoo SCRIPT ARGS``: the Zoo's scripts with our algorithms registered."""

from sb3_tocla.zoo import main

if __name__ == "__main__":
    main()
