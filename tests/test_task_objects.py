"""The task categories (flower, ornament, kettle, pen, screwdriver, pliers, racket) and the task scenes."""

import numpy as np
import pytest
import trimesh

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance
from demo2robot.datasets.synthetic.task_objects import ALL_CATEGORIES, TASK_CATEGORIES
from demo2robot.simulation.scene import TaskScene, build_object
from demo2robot.simulation.tasks import TASKS


@pytest.mark.parametrize("name", sorted(TASK_CATEGORIES))
def test_task_categories_build_one_closed_piece_with_every_group(name):
    for index in range(2):
        inst = make_instance(TASK_CATEGORIES[name], index)
        labels = np.bincount(inst.labels, minlength=inst.n_groups)
        assert (labels > 0).all(), f"{name} {index}: empty groups {labels}"
        fine = trimesh.Trimesh(inst.color_mesh.vertices, inst.color_mesh.faces, process=False)
        assert len(fine.split(only_watertight=False)) == 1 and fine.volume > 0


def test_task_categories_stay_out_of_the_benchmark_set():
    assert not set(TASK_CATEGORIES) & set(CATEGORIES)
    assert set(ALL_CATEGORIES) == set(CATEGORIES) | set(TASK_CATEGORIES)


def test_task_scenes_put_every_keypoint_on_its_group_and_the_objects_on_the_table():
    for task in TASKS.values():
        for role, specs in (("demo", task.demo_objects), ("target", task.target_objects)):
            for spec in specs:
                o = build_object(spec)
                assert abs(o.vertices[:, 2].min()) < 1e-9  # resting on z = 0
                assert abs((o.vertices.max(0) - o.vertices.min(0)).max() - spec.extent) < 1e-9
        scene = TaskScene(task, "demo")
        for step in task.steps:
            p, n = scene.contact_point(step.object, step.keypoint)
            o = scene.objects[step.object]
            group = task.keypoint(step.keypoint).groups[o.spec.category]
            nearest = np.argmin(np.linalg.norm(o.vertices - p, axis=1))
            assert o.group_names[o.labels[nearest]] == group
        # demo and target objects differ (other instances, or another category)
        assert [(s.category, s.index) for s in task.demo_objects] != [(s.category, s.index) for s in task.target_objects]
