"""Print the bundled Fast DDS profile's path (for ``FASTRTPS_DEFAULT_PROFILES_FILE``)."""

from . import bundled_profile

if __name__ == '__main__':
    print(bundled_profile())
