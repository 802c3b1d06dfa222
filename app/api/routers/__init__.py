"""The service's routes, one :class:`fastapi.APIRouter` a resource; :func:`app.api.service.create_app` includes them."""
