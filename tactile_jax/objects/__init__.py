"""Object catalog, user-mesh loading, the simulated laser scanner, the object database and the
part database (§5.2)."""

from .catalog import S_OBJ_MAX, SUBSETS, display_name, make_object, make_subset, object_names
from .database import (DatabaseParams, ObjectDatabase, build_database, default_cache_dir,
                       load_cached, load_database)
from .meshio import LoadOptions, LoadReport, MeshLoadError, load_folder, load_mesh
from .scanner import ScannerConfig, scan_object, widest_unexplored_cone
from .views import partial_view
from .pybullet_objects import FetchError, fetch_pybullet_objects
from .parts import (Part, PartDatabase, assemble_part_database, part_database_key, parts_from_scan,
                    read_part_database, write_part_database)
