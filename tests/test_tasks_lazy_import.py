"""`takeapart.tasks` loads its modules lazily: the lookup table comes without scipy.optimize,
and every exported name is still the defining module's object."""

import subprocess
import sys

import takeapart.tasks as tasks


def test_every_exported_name_resolves_to_its_module_object():
    import importlib

    for name in tasks.__all__:
        value = getattr(tasks, name)
        module = tasks._EXPORTS.get(name, "release")
        assert value is getattr(importlib.import_module(f"takeapart.tasks.{module}"), name)
    assert set(tasks.__all__) <= set(dir(tasks))
    assert callable(tasks.release)  # the function, not the submodule of the same name


def test_lookup_table_does_not_load_scipy_optimize():
    code = (
        "import sys\n"
        "from takeapart.tasks import LookupTable, release\n"
        "import takeapart.tasks.placement\n"
        "LookupTable.default()\n"
        "assert 'scipy.optimize' not in sys.modules, 'scipy.optimize loaded'\n"
        "import takeapart.tasks as t\n"
        "from takeapart.tasks import TaskBook\n"
        "assert 'scipy.optimize' in sys.modules and t.state.TaskBook is TaskBook\n"
        "try:\n"
        "    t.no_such_name\n"
        "except AttributeError as e:\n"
        "    assert 'no_such_name' in str(e)\n"
        "else:\n"
        "    raise SystemExit('no AttributeError')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
