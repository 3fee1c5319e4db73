"""The type stubs (fpr/_fpr.pyi) describe the runtime module: same names, fields, methods."""

import ast
import inspect
from pathlib import Path

import pytest

import fpr
import fpr._fpr as ext

STUB = Path(fpr.__file__).with_name("_fpr.pyi")


def stub_classes():
    tree = ast.parse(STUB.read_text())
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            attrs, methods = [], []
            for item in node.body:
                if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    attrs.append(item.target.id)
                elif isinstance(item, ast.FunctionDef):
                    methods.append(item.name)
            out[node.name] = (attrs, methods)
    return out


def test_stub_is_shipped():
    assert STUB.is_file()
    assert Path(fpr.__file__).with_name("py.typed").is_file()


def stub_functions():
    tree = ast.parse(STUB.read_text())
    return {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}


def test_module_names_match():
    classes = stub_classes()
    runtime = {n for n, v in vars(ext).items() if inspect.isclass(v)}
    assert set(classes) == runtime
    functions = {n for n, v in vars(ext).items() if inspect.isbuiltin(v) or inspect.isfunction(v)}
    private = {"_cli", "_cleanup", "_message_layouts", "_message_constants", "_message_decode", "_message_encode"}
    assert set(stub_functions()) == functions == {"simulate", "read_mcap", "identify", "identify_whole"} | private
    # Pure-Python functions of the package (not in the extension's stub).
    python = {"campaign"}
    assert sorted(fpr.__all__) == sorted([*classes, *(functions - private), "__version__", *python])


def test_function_signatures_match():
    for name, node in stub_functions().items():
        sig = inspect.signature(getattr(ext, name))
        args = node.args
        stub = [a.arg for a in args.posonlyargs + args.args] + [a.arg for a in args.kwonlyargs]
        assert list(sig.parameters) == stub, name
        kwonly = [p for p, v in sig.parameters.items() if v.kind is inspect.Parameter.KEYWORD_ONLY]
        assert kwonly == [a.arg for a in args.kwonlyargs], name


def test_members_exist():
    for name, (attrs, methods) in stub_classes().items():
        cls = getattr(ext, name)
        for m in [*attrs, *methods]:
            if issubclass(cls, BaseException):
                continue  # attributes are set on instances when raised
            if m == "__getattr__":
                continue  # a type slot (tp_getattro) in pyo3, not a class attribute
            assert hasattr(cls, m), f"{name}.{m} is in the stub but not at runtime"


def test_result_fields_match_stub():
    classes = stub_classes()
    for cls in (fpr.Kinematics, fpr.Dynamics, fpr.FullModel, fpr.Singularity, fpr.GeometricSolution):
        assert list(cls.fields) == classes[cls.__name__][0]


@pytest.mark.parametrize("name", ["Robot", "Controller", "Status", "Run", "McapLog", "DaemonClient", "Plant", "PlantBatch", "CampaignRunner"])
def test_runtime_properties_are_in_stub(name):
    attrs, methods = stub_classes()[name]
    public = {n for n in dir(getattr(fpr, name)) if not n.startswith("_")}
    assert public <= set(attrs) | set(methods)
